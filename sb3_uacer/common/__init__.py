"""What UACERSAC and the adversarial methods share: Q aggregations, the vectorized ensemble, actor choice."""
