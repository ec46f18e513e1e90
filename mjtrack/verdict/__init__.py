"""The verdict on a run: Theorem 1's checks, STL requirements, the status table, and closed-form predictions."""
