"""What a user sees: Rerun recordings, overlay videos, matplotlib plots, notebook widgets
and the headless notebook runner."""
