"""The Rerun recording of label runs (issue 19): conversions, the live and offline feeds, read back."""
