"""Files in and out: images, bounded JSON, Photoshop layers, the output policy."""
