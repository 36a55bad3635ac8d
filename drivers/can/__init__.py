"""CAN driver (python-can 4.6): any python-can interface by name; frame layout from config."""
