"""Computer vision on the stereo images: rectification, corners, sparse stereo matching and triangulation."""
