"""Interfaces to the tools GN&C engineers already use: MATLAB (``.mat`` files that
``load`` and ``ss`` read), python-control (named systems) and xarray/netCDF (labelled
arrays with units). Edge layer: reads results, never runs a simulation."""
