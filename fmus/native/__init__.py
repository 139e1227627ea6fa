"""Native FMUs: the plant and every controller as FMI 2.0 co-simulation FMUs compiled from C, no Python on the host.

``src/`` holds the C sources (portable C99, libc and libm only): the model API ``upfc_model.h``, the two models
(``plant_model.c``, a port of ``plant/``; ``controller_model.c``, exact zero-order-hold LTI stepping), and one thin
FMI 2.0 layer ``fmi2_cs.c``. The Python side generates, per FMU, the variable table, the controller matrices and
the modelDescription.xml, compiles the binary and zips the FMU with its ``sources/``:

    from fmus.native.build import build_native_fmus
    paths = build_native_fmus("build/fmus/native", sets=("published", "pi"))   # {fmu name: Path to .fmu}
"""
