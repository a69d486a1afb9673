"""The paper's reported numbers (docs/paper-results.md).

Liang et al., IROS 2020, force errors in newtons, one membrane layer unless stated.
Table III's values were lost in the text extraction: only the trend is known (both errors grow
with the number of layers, by a very small amount).
"""

FREQUENCIES = (0.25, 0.5, 1.0)
STEP = 1e-3   # the communication (sampling) step of the experiments [s], 1 kHz (Section IV)

# Table I: BCITSMC e_rms with k_i = 3947.61 and with k_i = 0 (the row labels of the suites' Table I runs)
WITH_KI, KI_0 = "k_i = 3947.61", "k_i = 0"
TABLE1 = {
    WITH_KI: {"e_rms": (0.0023, 0.0033, 0.0039)},
    KI_0: {"e_rms": (0.0016, 0.0016, 0.0017)},
}

# Table III: the row labels of the suites' runs on 1, 2 and 3 membrane layers (values lost)
LAYERS = ("1 layer", "2 layers", "3 layers")

# Table II: k_i = 3947.61 for PIDC and SMCC, k_i = 0 for ITSMC and BCITSMC
TABLE2 = {
    "PIDC": {"e_rms": (0.0063, 0.0071, 0.0108), "e_max": (0.0181, 0.0141, 0.0257)},
    "SMCC": {"e_rms": (0.0059, 0.0053, 0.0089), "e_max": (0.0197, 0.0199, 0.0279)},
    "ITSMC": {"e_rms": (0.0027, 0.0027, 0.0034), "e_max": (0.0066, 0.0071, 0.0083)},
    "BCITSMC": {"e_rms": (0.0016, 0.0016, 0.0017), "e_max": (0.0052, 0.0045, 0.0057)},
}


def lookup(table: str, row: str, metric: str, frequency: float):
    """The paper's value for (table, row, metric, frequency), or None if the paper has none."""
    data = {"table1": TABLE1, "table2": TABLE2}.get(table, {})
    values = data.get(row, {}).get(metric)
    if values is None or frequency not in FREQUENCIES:
        return None
    return values[FREQUENCIES.index(frequency)]
