"""Model layer: vehicle files, their validation, and the frozen parameters they build."""
