"""Support code of the tests: the headless-browser harness of the Rerun web viewer."""
