"""lipcal's test suite; it mirrors the package (``tests/tracking/test_flow.py`` tests ``lipcal/tracking/flow.py``)."""
