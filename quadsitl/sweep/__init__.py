"""Sweeps: many in-process flights over scenarios, perturbations, gain sets and seeds.

:mod:`.spec` reads a sweep specification (TOML) into its cases; :mod:`.case` flies one
case and turns it into a row of inputs and metrics; :mod:`.engine` runs the cases on Dask
(or serially) and journals their rows (:mod:`.journal`), :mod:`.command` is
``quadsitl sweep``.
"""
