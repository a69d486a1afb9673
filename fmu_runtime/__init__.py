"""The FMU runtime: what ships inside every usmforce FMU, below the plant and the controllers.

- `interface`: variable tables (`Var`), their range checks (`check_values`, `ParameterError`)
  and the SI base units; the single source of every FMU's interface.
- `slave`: the table-driven pythonfmu slave base (`TableSlave`) every FMU's slave subclasses.

The one-way rule: this package imports only the standard library and pythonfmu, and only by
relative imports of its own modules; the plant (`plant_fmu/`) and controller (`controller_fmu/`)
packages import it and nothing else of the project, so the build copies the three folders into
an FMU unchanged. Installed, the package is `usmforce.runtime`; inside an FMU it sits beside the
model's package under a parent unique to that FMU (see `usmforce.tools.build`).
"""
