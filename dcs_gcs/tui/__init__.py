"""The operator's Textual terminal UI (``dcs-gcs tui``)."""
