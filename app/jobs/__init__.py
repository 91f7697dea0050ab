"""Jobs: deforming, resizing, animating, comparing, videos and batches."""
