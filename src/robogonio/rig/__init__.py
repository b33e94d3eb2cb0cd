"""The cell's devices: their Protocols, the real drivers and the digital twin (``sim``)."""
