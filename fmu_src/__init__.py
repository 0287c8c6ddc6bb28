"""The FMU slave's source, installed as ``cablestation.fmu_src`` so that ``cablestation.fmu``
can build the FMU from an installed package too."""
