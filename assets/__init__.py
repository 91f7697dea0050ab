"""Sample photographs and projects (package data, read by ebd.resources)."""
