"""The software retina."""
