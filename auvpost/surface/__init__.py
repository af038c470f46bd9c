"""3D models from range sensors: the returns placed with the pose at their own times, filtered, meshed, cropped."""
