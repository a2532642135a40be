"""The results tables of the thesis as data: each table's runs (experiment + overrides),
its rows, columns (the thesis' abbreviations -> bevlab class names) and extra columns.

A row reads ``<prefix>/IoU/<class>`` and ``<prefix>/mIoU`` from its run's ``metrics.json``:
``val`` (the run's own model), ``pretrain/val`` (the RendBEV pretraining stage of a
fine-tuning recipe, so that one pretraining serves every table that shows it),
``pretrain/baseline/IPM`` and ``pretrain/baseline/depth_unprojection`` (the label-free
baselines, evaluated on the same split in that stage), ``viewpoint/<rig>`` (the model seen from another camera mounting). A row without a
run exists only as published numbers (other methods; paths bevlab has not built).
Over 400 lines because it is data: one block a table.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Run:
    """One training job: ``bevlab-train +experiment=<experiment> <overrides>``."""

    experiment: str
    overrides: tuple[str, ...] = ()


def seeded(run: Run, seed: int) -> Run:
    """``run`` trained with seed ``seed`` (seed 0 is the run itself: the configs' default)."""
    return run if seed == 0 else Run(run.experiment, (*run.overrides, f"seed={seed}"))


@dataclass(frozen=True)
class Row:
    method: str  # the thesis' row label (matches the paper CSV)
    run: Run | None = None  # None: published numbers only
    prefix: str = "val"
    group: str = ""  # e.g. the BEV label percentage
    bevlab: bool = False  # an extra row of bevlab, not in the thesis
    note: str = ""  # why a row has no run, or how it differs from the thesis
    dataset: str = ""  # the row's dataset where it differs from its table's (Table 3.3)
    published: bool = False  # another method's published numbers: no bevlab row at all


@dataclass(frozen=True)
class Table:
    id: str  # "3.1"
    title: str
    dataset: str  # nuscenes | kitti360 | vssim: the data the thesis used
    columns: tuple[tuple[str, str], ...]  # (thesis header, bevlab class name)
    rows: tuple[Row, ...]
    mean: str = "Mean"  # the thesis' header of the mean column
    extra: str | None = None  # "delta" (vs scratch, same group) | "drop" (vs first row) | "split"
    group_name: str = ""  # header of the group column ("BEV (%)"), "" when there is none
    paper: str | None = field(default=None)  # paper CSV name; None: table_<id>.csv
    thesis: bool = True  # False: a bevlab study the thesis has no table for

    @property
    def paper_file(self) -> str:
        return self.paper or f"table_{self.id.replace('.', '_')}.csv"


NUSCENES = (
    ("Driv.", "drivable_area"),
    ("Cross.", "ped_crossing"),
    ("Sw.", "walkway"),
    ("Cprk.", "carpark"),
    ("Bus", "bus"),
    ("Bike", "bicycle"),
    ("Car", "car"),
    ("C.V.", "construction_vehicle"),
    ("Motor.", "motorcycle"),
    ("Trailer", "trailer"),
    ("Truck", "truck"),
    ("Ped.", "pedestrian"),
    ("Cone", "traffic_cone"),
    ("Barrier", "barrier"),
)
KITTI360 = (
    ("Road", "road"),
    ("Sidewalk", "sidewalk"),
    ("Building", "building"),
    ("Terrain", "terrain"),
    ("Person", "person"),
    ("2-Wheeler", "two_wheeler"),
    ("Car", "car"),
    ("Truck", "truck"),
)
VSSIM_42 = (
    ("Road", "road"),
    ("Sidew.", "sidewalk"),
    ("Build.", "building"),
    ("Wall", "wall"),
    ("Veget.", "vegetation"),
    ("Terrain", "terrain"),
    ("Car", "car"),
    ("Truck", "truck"),
)
VSSIM = tuple(
    (("Sidewalk", c) if h == "Sidew." else ("Building", c) if h == "Build." else (h, c))
    for h, c in VSSIM_42
)

# object classes of every scheme ("split": layout and object means; the trend check)
OBJECTS = frozenset(
    {
        "bus",
        "bicycle",
        "car",
        "construction_vehicle",
        "motorcycle",
        "trailer",
        "truck",
        "pedestrian",
        "traffic_cone",
        "barrier",
        "person",
        "two_wheeler",
    }
)
NUSCENES_FRACTIONS = ("5", "10", "20", "40")
KITTI360_FRACTIONS = ("1", "10", "50")
SEEN = (
    ("Default", "vssim_default"),
    ("Bottom", "vssim_bottom"),
    ("Top-Left", "vssim_top_left"),
    ("Roll", "vssim_roll_p5"),
)
UNSEEN = (
    ("Pitch --", "vssim_pitch_m10"),
    ("Pitch -", "vssim_pitch_m5"),
    ("Pitch +", "vssim_pitch_p5"),
    ("Pitch ++", "vssim_pitch_p10"),
)
HELD_OUT = (
    ("bevlab held-out: yaw +10", "heldout_yaw_p10"),
    ("bevlab held-out: yaw -10", "heldout_yaw_m10"),
    ("bevlab held-out: height +0.8 m", "heldout_height_p08"),
    ("bevlab held-out: pitch +7", "heldout_pitch_p7"),
)

NU_RENDBEV = Row("RendBEV (M3D v2)", Run("nuscenes_5pct"), "pretrain/val")
KI_RENDBEV = Row("RendBEV (M3D v2)", Run("kitti360_1pct"), "pretrain/val")
BTS_NOTE = "density field (bevlab.render.density) trained on the same videos, volumetric rendering"


def _fractions(
    dataset: str, fractions: tuple[str, ...], scratch_label: str, ours: str, bts: bool
) -> tuple[Row, ...]:
    rows = []
    for f in fractions:
        rows.append(Row(scratch_label, Run(f"{dataset}_{f}pct_scratch"), group=f))
        if bts:
            rows.append(Row("RendBEV (BtS)", Run(f"{dataset}_{f}pct_bts"), group=f))
        rows.append(Row(ours, Run(f"{dataset}_{f}pct"), group=f))
    return tuple(rows)


def _published(methods: tuple[str, ...], group: str) -> tuple[Row, ...]:
    return tuple(Row(m, group=group, published=True) for m in methods)


TABLES: tuple[Table, ...] = (
    Table(
        "3.1",
        "nuScenes, no BEV supervision",
        "nuscenes",
        NUSCENES,
        (
            Row("IPM", Run("nuscenes_5pct"), "pretrain/baseline/IPM"),
            Row("Depth Unproj.", Run("nuscenes_5pct"), "pretrain/baseline/depth_unprojection"),
            NU_RENDBEV,
        ),
    ),
    Table(
        "3.2",
        "KITTI-360, no BEV supervision",
        "kitti360",
        KITTI360,
        (
            Row("IPM", Run("kitti360_1pct"), "pretrain/baseline/IPM"),
            Row("Depth Unproj.", Run("kitti360_1pct"), "pretrain/baseline/depth_unprojection"),
            Row("RendBEV (BtS)", Run("kitti360_1pct_bts"), "pretrain/val", note=BTS_NOTE),
            KI_RENDBEV,
        ),
        mean="mIoU",
    ),
    Table(
        "3.4",
        "nuScenes, label fractions: semi-supervised methods vs RendBEV fine-tuned",
        "nuscenes",
        NUSCENES,
        tuple(
            r
            for f in NUSCENES_FRACTIONS
            for r in (
                *_published(
                    ("II-Model [78]", "MT [79]", "CPS [80]", "UniMatch [81]", "Semi-BEVseg [63]"), f
                ),
                Row("RendBEV (M3D v2)", Run(f"nuscenes_{f}pct"), group=f),
            )
        ),
        group_name="BEV (%)",
    ),
    Table(
        "3.5",
        "KITTI-360, label fractions: LetsMap, SkyEye vs RendBEV fine-tuned",
        "kitti360",
        KITTI360,
        tuple(
            r
            for f in KITTI360_FRACTIONS
            for r in (
                *_published(("LetsMap [61]", "SkyEye [25]"), f),
                Row("RendBEV (BtS)", Run(f"kitti360_{f}pct_bts"), group=f),
                Row("RendBEV (M3D v2)", Run(f"kitti360_{f}pct"), group=f),
            )
        ),
        mean="mIoU",
        group_name="BEV (%)",
    ),
    Table(
        "3.6",
        "nuScenes, label fractions: from scratch vs RendBEV pretraining",
        "nuscenes",
        NUSCENES,
        _fractions("nuscenes", NUSCENES_FRACTIONS, "from scratch", "RendBEV (M3D v2)", False),
        extra="delta",
        group_name="BEV (%)",
    ),
    Table(
        "3.7",
        "KITTI-360, label fractions: from scratch vs RendBEV pretraining",
        "kitti360",
        KITTI360,
        _fractions("kitti360", KITTI360_FRACTIONS, "from scratch", "RendBEV (M3D v2)", True),
        mean="mIoU",
        extra="delta",
        group_name="BEV (%)",
    ),
    Table(
        "3.8",
        "nuScenes, sequence ablation (target frames)",
        "nuscenes",
        NUSCENES,
        (
            Row("t' = t", Run("seq_t")),
            Row("t' in t-1..t+1", Run("seq_t-1_t+1")),
            Row(
                "t' in t-1..t+6",
                Run("nuscenes_5pct"),
                "pretrain/val",
                note="the default RendBEV pretraining (same config as seq_t-1_t+6)",
            ),
        ),
    ),
    Table(
        "3.9",
        "KITTI-360, Simple-BEV as the BEV network",
        "kitti360",
        KITTI360,
        (
            Row(
                "RendBEV",
                Run("simplebev_kitti360_1pct_bts"),
                "pretrain/val",
                group="0.0",
                note=BTS_NOTE + " (the pretraining of simplebev_kitti360_1pct_bts)",
            ),
            *(
                r
                for f in KITTI360_FRACTIONS
                for r in (
                    Row("from scratch", Run(f"simplebev_kitti360_{f}pct_scratch"), group=f),
                    Row("RendBEV", Run(f"simplebev_kitti360_{f}pct_bts"), group=f),
                )
            ),
        ),
        mean="mIoU",
        group_name="BEV (%)",
    ),
    Table(
        "3.10",
        "nuScenes, depth perturbations",
        "nuscenes",
        NUSCENES,
        (
            Row("none", Run("nuscenes_5pct"), "pretrain/val"),
            Row("M3D v2-G -> M3D v2-S", Run("depth_small")),
            Row("+-G(0.5 m)", Run("depth_noise_0.5")),
        ),
    ),
    Table(
        "3.11",
        "nuScenes, pose noise on the target frames",
        "nuscenes",
        NUSCENES,
        (
            Row("translation none, rotation none", Run("nuscenes_5pct"), "pretrain/val"),
            Row("translation G(0.1 m), rotation none", Run("pose_trans_0.1")),
            Row("translation G(0.5 m), rotation none", Run("pose_trans_0.5")),
            Row("translation G(0.1 m), rotation G(1 deg)", Run("pose_trans_0.1_rot_1")),
            Row("translation G(0.5 m), rotation G(2.5 deg)", Run("pose_trans_0.5_rot_2.5")),
        ),
    ),
    Table(
        "3.12",
        "KITTI-360, PV supervision: ground truth vs pseudolabels",
        "kitti360",
        KITTI360,
        (
            Row("RendBEV (M3Dv2), GT PV", Run("pv_gt")),
            Row(
                "RendBEV (M3Dv2), pseudolabels",
                Run("kitti360_1pct"),
                "pretrain/val",
                note="the default RendBEV pretraining (same config as pv_pseudo)",
            ),
        ),
        mean="mIoU",
    ),
    Table(
        "4.2",
        "VS-Sim, Simple-BEV trained on Default, tested on the 8 viewpoints",
        "vssim",
        VSSIM_42,
        tuple(Row(name, Run("vssim_default"), f"viewpoint/{rig}") for name, rig in SEEN + UNSEEN),
        mean="mIoU",
        extra="drop",
    ),
    Table(
        "4.3",
        "VS-Sim, trained on the mix (Default, Bottom, Top-Left, Roll), seen viewpoints",
        "vssim",
        VSSIM,
        tuple(Row(n, Run("vssim_mix"), f"viewpoint/{r}") for n, r in SEEN),
        mean="mIoU",
    ),
    Table(
        "4.4",
        "VS-Sim, trained on the mix, unseen pitched viewpoints",
        "vssim",
        VSSIM,
        tuple(Row(n, Run("vssim_mix"), f"viewpoint/{r}") for n, r in UNSEEN),
        mean="mIoU",
    ),
    Table(
        "4.2-gravity",
        "bevlab: Table 4.2 with gravity-aligned lifting (trained on Default)",
        "vssim",
        VSSIM_42,
        tuple(
            Row(
                n,
                Run("vssim_default", ("model.view_transformer.frame=gravity",)),
                f"viewpoint/{r}",
                bevlab=True,
            )
            for n, r in SEEN + UNSEEN
        ),
        mean="mIoU",
        extra="drop",
        paper="table_4_2.csv",
    ),
    Table(
        "motion",
        "bevlab: moving objects, static world vs plain RendBEV vs masking (all, what moved) vs BEV "
        "flow (ungated, gated)",
        "synthetic_nuscenes",
        NUSCENES,
        (
            Row("static world (upper reference)", Run("motion_static"), bevlab=True),
            Row("moving world, plain RendBEV", Run("motion_plain"), bevlab=True),
            Row("moving world, dynamic-class masking", Run("motion_mask"), bevlab=True),
            Row("moving world, masking what moved", Run("motion_mask_moved"), bevlab=True),
            Row("moving world, BEV flow", Run("motion_flow"), bevlab=True),
            Row("moving world, gated BEV flow", Run("motion_flow_gated"), bevlab=True),
        ),
        extra="split",
        thesis=False,
    ),
    Table(
        "objects",
        "bevlab: rendering supervision that sees objects vs the thesis' RendBEV (moving world)",
        "synthetic_nuscenes",
        NUSCENES,
        (
            Row(
                "depth unprojection",
                Run("motion_plain"),
                "baseline/depth_unprojection",
                bevlab=True,
            ),
            Row("RendBEV (thesis default)", Run("motion_plain"), bevlab=True),
            Row("+ object-aware rendering", Run("rendbev_plus_objects"), bevlab=True),
            Row(
                "+ weights counted on rendered pixels",
                Run("rendbev_plus_rendered_weights"),
                bevlab=True,
            ),
        ),
        extra="split",
        thesis=False,
    ),
    Table(
        "4.2-random",
        "bevlab: random rigs per sequence + gravity lifting, all viewpoints",
        "vssim",
        VSSIM_42,
        tuple(
            Row(n, Run("vssim_random"), f"viewpoint/{r}", bevlab=True)
            for n, r in SEEN + UNSEEN + HELD_OUT
        ),
        mean="mIoU",
        extra="drop",
        paper="table_4_2.csv",
    ),
)

COMPUTE = Table(
    "3.3",
    "training compute profile of the no-BEV-supervision runs",
    "",
    (),
    (
        Row("KITTI-360 (BtS)", Run("kitti360_1pct_bts"), "pretrain", dataset="kitti360"),
        Row("KITTI-360 (M3D v2)", Run("kitti360_1pct"), "pretrain", dataset="kitti360"),
        Row("nuScenes (M3D v2)", Run("nuscenes_5pct"), "pretrain", dataset="nuscenes"),
    ),
)


def by_id(table_id: str) -> Table:
    for t in (*TABLES, COMPUTE):
        if t.id == table_id:
            return t
    raise KeyError(f"no table '{table_id}'; expected one of {[t.id for t in (*TABLES, COMPUTE)]}")
