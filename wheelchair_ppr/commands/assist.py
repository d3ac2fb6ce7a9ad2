NAME="assist"
HELP="x"
def add_arguments(p): pass
def run(a): return 0
