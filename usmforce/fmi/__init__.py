"""FMU access: open an FMU and read its modelDescription (one way), info and validation."""
