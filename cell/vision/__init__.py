"""Image comparison with a golden reference: variation model, registration, blobs."""
