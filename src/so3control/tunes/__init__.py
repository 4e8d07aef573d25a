"""Built-in tuning specs (``so3control tune NAME``); the format is described in ``so3control.apps.tune``."""
