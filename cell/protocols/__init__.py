"""Wire contracts shared by a driver and its twin (register maps, line protocols)."""
