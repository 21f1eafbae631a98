//! (scope to be written with the layer)
