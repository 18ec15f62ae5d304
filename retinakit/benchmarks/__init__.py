"""The code behind ``retinakit bench <concern>``: one module per concern, figures in one run."""
