"""The plant side: USM stage + membrane + sensors (stage.py), force reference (reference.py), their FMU slaves (slaves.py)."""
