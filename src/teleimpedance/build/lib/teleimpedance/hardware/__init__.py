"""The hardware kit: the printed parts (``cad``), their renders and the wiring diagram."""
