"""The DEM material's law: the mu(I) fit of steady layers and the calibration of the drum's grains."""
