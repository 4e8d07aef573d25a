"""Built-in sweep specs (``so3control sweep NAME``); the format is described in ``so3control.apps.sweep``."""
