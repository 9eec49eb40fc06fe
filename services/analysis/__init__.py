"""Reading runs back: learning curves with intervals and training diagnostics."""
