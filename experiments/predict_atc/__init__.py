"""Long-term motion prediction on a real day of the ATC mall, to 60 s, beside the published client."""
