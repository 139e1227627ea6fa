"""Sources of the FMU slaves, copied into each FMU's ``resources/`` by :mod:`fmus.builder`.

Not meant to be imported from here: inside an FMU these files are top-level modules (``upfc_fmu_base``,
``upfc_controller_slave``, ``upfc_plant``) beside pythonfmu's runtime, the bundled ``upfc_physics`` (a copy of
``plant/``) and ``upfc_lti_kernel`` (a copy of ``controllers/lti_kernel.py``). This ``__init__`` only makes the
folder a package so that it ships in the wheel.
"""
