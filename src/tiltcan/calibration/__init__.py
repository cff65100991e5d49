"""Parameter identification (paper section IV, eq. 23-28): optimisers, `calibrate`, mounting zero."""
