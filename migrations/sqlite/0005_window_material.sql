-- What a WINDOW file needs of a sample beyond its optics: the thermal fields WINDOW's engine reads
-- (conductivity in W/(m K); emissivities, TIR and permeability 0..1; unknown until a lab gives
-- them), and whether the lab states the sample is the same on both sides (0 or 1), which lets a
-- back reflection that was not measured be taken equal to the front's.
ALTER TABLE samples ADD COLUMN conductivity_w_per_mk REAL;
ALTER TABLE samples ADD COLUMN emissivity_front REAL;
ALTER TABLE samples ADD COLUMN emissivity_back REAL;
ALTER TABLE samples ADD COLUMN tir REAL;
ALTER TABLE samples ADD COLUMN permeability_factor REAL;
ALTER TABLE samples ADD COLUMN same_both_sides INTEGER NOT NULL DEFAULT 0;
