"""Time-of-day maps on the real ATC mall: all-day BFF, hourly FF and hourly BFF for each afternoon hour."""
