//! gonio-core: the numerics and file formats of gonio.
