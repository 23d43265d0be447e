"""Pure numpy / OpenCV / scikit-learn: no Drake imports in this package."""
