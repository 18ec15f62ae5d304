"""The help panels (Typer's ``rich_help_panel``) options are grouped in, one wording for every
command: the common options stay in "Options" (first, within ~25 lines at 80 columns:
tests/test_cli_help.py); the rest follow under these titles."""

CONFIG_PANEL = "Settings from files"
SCENE_PANEL = "Scene"
LOCATOR_PANEL = "Locator"
TRAINING_PANEL = "Training"
OUTPUT_PANEL = "Output and resume"
RUNTIME_PANEL = "Runtime and backend"
LOG_PANEL = "Logging"
BASELINE_PANEL = "Baselines at the same pixel budget"
