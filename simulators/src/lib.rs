//! gonio-sim: simulated instruments that speak the same bytes as the real ones, and virtual
//! samples whose BSDF is known exactly.
