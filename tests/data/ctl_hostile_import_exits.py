"""A user's module that ends its process as it is imported."""

import os

os._exit(0)
