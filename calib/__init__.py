"""Dataset calibrations, installed as data of avgeom (`avgeom.calib`); read them with `avgeom.load_rig`."""
