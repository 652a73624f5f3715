//! Reading a saved recording back through the `rerun` CLI of the matching version.
