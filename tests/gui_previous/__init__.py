"""The operator screen's composition before it drew in place: the reference the current one must equal
pixel for pixel (tests/test_gui_screen.py)."""
