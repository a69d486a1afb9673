"""The build: every FMU of the project from the FMU-side sources and their variable tables.

A low layer: it reads the models' tables (usmforce.runtime, usmforce.plant, usmforce.controllers) and uses
usmforce.paths, files and errors, nothing of the host's run layers. `pythonfmu_flavour` (the pythonfmu FMUs,
fmus/), `native` (the native C FMUs, with the FMI version as its one parameter: fmus/native/ FMI 2.0,
fmus/fmi3/ FMI 3.0), `versions` (what differs between the FMI versions, one record each),
`native_sources` (the generated C, from the C templates in templates/), `description` (the
modelDescription of both versions, from the tables), `reproducible` (what makes two builds byte-identical).
`usmforce build` (usmforce.tools.build) adds the SSP archives and the compiled loop. (Named builder, not
build: tools take a folder named build/ for build output and skip it, linters and pytest among them.)
"""
