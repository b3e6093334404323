"""Backend-independent mixed-integer model (imports nothing else from pzc)."""
from pzc.ir.model import INF, Block, IRModel, Scaling, Structure, VarKind
from pzc.ir.solution import Solution, Start, Status

__all__ = ["INF", "Block", "IRModel", "Scaling", "Structure", "VarKind", "Solution", "Start", "Status"]
