"""Long-term motion prediction in the THÖR3 room, beside the published client."""
