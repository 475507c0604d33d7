"""Every study of the package: scenario dataclasses, runners, figures and the dissertation's
reference numbers, one subpackage or module per family (``demo``, ``edges``, ``nested``, ``dock``,
``walk``).

Importing a family registers its scenario dataclasses with :mod:`drake_coop.studies.registry`
(light: dataclasses only); its runner modules, which import the library and Drake, are imported
when a study runs. The library packages never import this package.
"""
