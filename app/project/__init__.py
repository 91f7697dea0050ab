"""Projects: the file, its timeline, and the editor's state and rules."""
