//! Checkpoints: the project's own format and the import of the authors' LibPvrnn checkpoints.
