import sys
from pathlib import Path

# tests/reference.py holds the slow reference implementations shared by several test files.
sys.path.insert(0, str(Path(__file__).parent))
