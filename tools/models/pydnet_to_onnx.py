"""PyDNet++ (optimized_pydnet++.tflite) to ONNX, opset 17, with an optional numerical check.

The converter reads the TFLite flatbuffer with the `tflite` package and writes the graph with
`onnx.helper`; it handles the operators this model uses: ADD, CONCATENATION, CONV_2D,
DEQUANTIZE (of constants), MAXIMUM, MUL, RESIZE_BILINEAR, STRIDED_SLICE, TRANSPOSE_CONV.

Interface of the ONNX file (NHWC, as the TFLite model):
  input  im0    float32 [1, 448, 640, 3]  RGB / 255
  output depth  float32 [1, 448, 640, 1]  the first (finest) TFLite output; relative depth
                                          that grows with distance (not inverse depth)

Activations are NCHW inside the graph (one Transpose after the input, one before the output).
MUL(x, a) followed by MAXIMUM(x, a*x) with 0 <= a <= 1 becomes LeakyRelu(alpha=a), which gives
the same values. The CONV_2D filters are stored as int8 (dynamic-range quantisation); they
are dequantised to float32, (q - zero_point) * scale, per tensor or per channel. The TFLite
runtime runs those convolutions as hybrid kernels that also round the activations to 8 bits
on the fly, per inference; the ONNX graph keeps float activations. --verify therefore
compares with two TFLite references: the same model with its int8 filters dequantised to
float32 (this checks the conversion itself), and the original file (this shows the effect of
the activation rounding, next to the original's own change under a 1-ulp input change and
the difference between its two TFLite kernel sets, XNNPACK and built-in). Each figure is the
worst over the frames.

usage (repository root, in a virtual environment):
  pip install numpy pillow tflite onnx onnxruntime ai-edge-litert
  python3 tools/models/pydnet_to_onnx.py --verify ../shared/data/real/office/frames
It prints one JSON line: output path, its sha256, and with --verify the differences and the
ONNX Runtime CPU time per frame.
"""
import argparse
import hashlib
import json
import os
import statistics
import sys
import time

import numpy as np
import onnx
import tflite
from onnx import TensorProto, helper, numpy_helper

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_TFLITE = os.path.join(REPO, "..", "shared", "models", "pydnet", "optimized_pydnet++.tflite")
DEFAULT_OUT = os.path.join(REPO, ".cache", "models", "pydnet.onnx")
VERIFY_FRAMES = ["000000.jpg", "000020.jpg", "000050.jpg", "000070.jpg", "000099.jpg"]
OPSET = 17
IR_VERSION = 8  # ONNX Runtime loads IR <= 10; 8 is what opset 17 needs.

# NHWC axis -> NCHW axis, and the permutations between the two layouts.
NHWC_TO_NCHW_AXIS = {0: 0, 1: 2, 2: 3, 3: 1}
TO_NCHW = [0, 3, 1, 2]
TO_NHWC = [0, 2, 3, 1]

BUILTIN_NAMES = {v: k for k, v in vars(tflite.BuiltinOperator).items() if not k.startswith("_")}
NP_TYPES = {
    tflite.TensorType.FLOAT32: np.float32,
    tflite.TensorType.FLOAT16: np.float16,
    tflite.TensorType.INT32: np.int32,
    tflite.TensorType.INT64: np.int64,
    tflite.TensorType.INT8: np.int8,
    tflite.TensorType.UINT8: np.uint8,
    tflite.TensorType.INT16: np.int16,
}
ACT_NONE, ACT_RELU, ACT_RELU_N1_TO_1, ACT_RELU6 = 0, 1, 2, 3
PAD_SAME, PAD_VALID = 0, 1


def sha256_of(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def options(op, cls):
    """The operator's builtin options table decoded as `cls`."""
    table = op.BuiltinOptions()
    o = cls()
    o.Init(table.Bytes, table.Pos)
    return o


def dequantize(q, scale, zero_point, axis):
    """(q - zero_point) * scale in float32; per channel along `axis` when scale has several
    entries."""
    scale = np.asarray(scale, np.float32)
    zp = np.zeros_like(scale, np.int64) if zero_point is None else np.asarray(zero_point, np.int64)
    if scale.size > 1:
        shape = [1] * q.ndim
        shape[axis] = -1
        scale, zp = scale.reshape(shape), zp.reshape(shape)
    return ((q.astype(np.int64) - zp).astype(np.float32) * scale).astype(np.float32)


class Converter:
    def __init__(self, buf, fuse_leaky_relu=True):
        self.model = tflite.Model.GetRootAsModel(buf, 0)
        if self.model.SubgraphsLength() != 1:
            raise ValueError("expected one subgraph")
        self.g = self.model.Subgraphs(0)
        self.fuse_leaky_relu = fuse_leaky_relu
        self.producer = {}  # tflite tensor index -> operator index
        self.consumers = {}  # tflite tensor index -> number of operator inputs using it
        self.nodes = []
        self.inits = []
        self.values = {}  # tflite tensor index -> (onnx name, layout "nchw" | "plain")
        self.consts = {}  # tflite tensor index -> numpy array (float32 after dequantisation)
        self.used_names = set()
        self.counter = 0

    # ---- tensors -------------------------------------------------------------------------
    def tensor(self, i):
        return self.g.Tensors(i)

    def shape(self, i):
        t = self.tensor(i)
        return [int(d) for d in t.ShapeAsNumpy()] if t.ShapeLength() else []

    def tname(self, i):
        return self.tensor(i).Name().decode()

    def unique(self, base):
        name = base
        while name in self.used_names:
            self.counter += 1
            name = f"{base}_{self.counter}"
        self.used_names.add(name)
        return name

    def raw_const(self, i):
        """The stored data of tensor i as a numpy array (None if it has no buffer data)."""
        t = self.tensor(i)
        b = self.model.Buffers(t.Buffer())
        if b is None or b.DataLength() == 0:
            return None
        dtype = NP_TYPES.get(t.Type())
        if dtype is None:
            raise ValueError(f"tensor {self.tname(i)}: unsupported type {t.Type()}")
        data = b.DataAsNumpy().tobytes()
        return np.frombuffer(data, dtype=dtype).reshape(self.shape(i)).copy()

    def const(self, i):
        """Tensor i as a float32/int array, dequantised if it is stored quantised."""
        if i in self.consts:
            return self.consts[i]
        a = self.raw_const(i)
        if a is None:
            return None
        t = self.tensor(i)
        q = t.Quantization()
        if t.Type() in (tflite.TensorType.INT8, tflite.TensorType.UINT8, tflite.TensorType.INT16) \
                and q is not None and q.ScaleLength() > 0:
            zp = q.ZeroPointAsNumpy() if q.ZeroPointLength() else None
            a = dequantize(a, q.ScaleAsNumpy(), zp, q.QuantizedDimension())
        self.consts[i] = a
        return a

    def add_init(self, base, array):
        name = self.unique(base)
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(array), name))
        return name

    def node(self, op_type, inputs, base, **attrs):
        out = self.unique(base)
        self.nodes.append(helper.make_node(op_type, inputs, [out], name=self.unique("n:" + out), **attrs))
        return out

    def act_input(self, i):
        """ONNX name of an activation tensor (kept NCHW when 4-D)."""
        if i not in self.values:
            raise ValueError(f"tensor {self.tname(i)} used before it is produced")
        return self.values[i][0]

    def operand(self, i, other_rank):
        """An elementwise operand: an activation, or a constant laid out to broadcast against
        a 4-D NCHW activation (TFLite broadcasts against NHWC)."""
        if i in self.values:
            return self.values[i][0]
        a = self.const(i)
        if a is None:
            raise ValueError(f"tensor {self.tname(i)} has no producer and no data")
        a = a.astype(np.float32) if a.dtype.kind == "f" else a
        if other_rank == 4 and a.ndim > 0 and a.size > 1:
            # right-aligned NHWC broadcast -> full rank-4, then to NCHW
            a = a.reshape([1] * (4 - a.ndim) + list(a.shape)).transpose(TO_NCHW)
        return self.add_init(self.tname(i), a)

    def activation(self, x, fused, base):
        if fused == ACT_NONE:
            return x
        if fused == ACT_RELU:
            return self.node("Relu", [x], base + "/relu")
        if fused in (ACT_RELU6, ACT_RELU_N1_TO_1):
            lo, hi = (0.0, 6.0) if fused == ACT_RELU6 else (-1.0, 1.0)
            lo_n = self.add_init(base + "/clip_min", np.array(lo, np.float32))
            hi_n = self.add_init(base + "/clip_max", np.array(hi, np.float32))
            return self.node("Clip", [x, lo_n, hi_n], base + "/clip")
        raise ValueError(f"{base}: unsupported fused activation {fused}")

    def set_output(self, i, name):
        self.values[i] = (name, "nchw" if len(self.shape(i)) == 4 else "plain")

    # ---- padding ---------------------------------------------------------------------------
    @staticmethod
    def same_pads(in_size, k, s, d):
        """TFLite SAME padding (before, after) for one spatial axis."""
        eff = (k - 1) * d + 1
        out = (in_size + s - 1) // s
        total = max((out - 1) * s + eff - in_size, 0)
        return total // 2, total - total // 2

    # ---- operators -----------------------------------------------------------------------
    def conv2d(self, op, base):
        o = options(op, tflite.Conv2DOptions)
        ins = list(op.InputsAsNumpy())
        x_i, w_i = ins[0], ins[1]
        b_i = ins[2] if len(ins) > 2 and ins[2] >= 0 else None
        w = self.const(w_i)  # [O, KH, KW, I]
        if w is None:
            raise ValueError(f"{base}: non-constant filter")
        in_shape = self.shape(x_i)  # NHWC
        kh, kw = w.shape[1], w.shape[2]
        sh, sw = o.StrideH(), o.StrideW()
        dh, dw = o.DilationHFactor(), o.DilationWFactor()
        if o.Padding() == PAD_SAME:
            ph = self.same_pads(in_shape[1], kh, sh, dh)
            pw = self.same_pads(in_shape[2], kw, sw, dw)
        else:
            ph = pw = (0, 0)
        groups = in_shape[3] // w.shape[3]
        inputs = [self.act_input(x_i), self.add_init(self.tname(w_i), w.transpose(0, 3, 1, 2))]
        if b_i is not None:
            inputs.append(self.add_init(self.tname(b_i), self.const(b_i).astype(np.float32)))
        y = self.node("Conv", inputs, base + ("/conv" if o.FusedActivationFunction() else ""),
                      kernel_shape=[kh, kw], strides=[sh, sw], dilations=[dh, dw],
                      pads=[ph[0], pw[0], ph[1], pw[1]], group=groups)
        return self.activation(y, o.FusedActivationFunction(), base)

    def transpose_conv(self, op, base):
        o = options(op, tflite.TransposeConvOptions)
        ins = list(op.InputsAsNumpy())
        shape_i, w_i, x_i = ins[0], ins[1], ins[2]
        b_i = ins[3] if len(ins) > 3 and ins[3] >= 0 else None
        out_shape = [int(v) for v in self.const(shape_i)]  # NHWC
        w = self.const(w_i)  # [O, KH, KW, I]
        in_shape = self.shape(x_i)
        kh, kw = w.shape[1], w.shape[2]
        sh, sw = o.StrideH(), o.StrideW()
        pads_b, pads_e, out_pad = [], [], []
        for in_sz, out_sz, k, s in ((in_shape[1], out_shape[1], kh, sh), (in_shape[2], out_shape[2], kw, sw)):
            # full (uncropped) transposed-conv extent minus the requested output size
            total = (in_sz - 1) * s + k - out_sz
            before = max(total, 0) // 2 if o.Padding() == PAD_SAME else 0
            after = total - before
            pads_b.append(before)
            pads_e.append(max(after, 0))
            out_pad.append(max(-after, 0))
        inputs = [self.act_input(x_i), self.add_init(self.tname(w_i), w.transpose(3, 0, 1, 2))]
        if b_i is not None:
            inputs.append(self.add_init(self.tname(b_i), self.const(b_i).astype(np.float32)))
        attrs = dict(kernel_shape=[kh, kw], strides=[sh, sw], pads=pads_b + pads_e)
        if any(out_pad):
            attrs["output_padding"] = out_pad
        fused = o.FusedActivationFunction() if hasattr(o, "FusedActivationFunction") else ACT_NONE
        y = self.node("ConvTranspose", inputs, base + ("/deconv" if fused else ""), **attrs)
        return self.activation(y, fused, base)

    def binary(self, op, base, onnx_op, opt_cls):
        ins = list(op.InputsAsNumpy())
        rank = max(len(self.shape(i)) for i in ins)
        a, b = (self.operand(i, rank) for i in ins)
        fused = options(op, opt_cls).FusedActivationFunction() if opt_cls and op.BuiltinOptions() else ACT_NONE
        y = self.node(onnx_op, [a, b], base + ("/op" if fused else ""))
        return self.activation(y, fused, base)

    def leaky_alpha(self, x_i, m_i):
        """alpha if tensor m_i is MUL(x_i, scalar alpha) used only here, 0 <= alpha <= 1."""
        k = self.producer.get(m_i)
        if k is None or self.consumers.get(m_i) != 1 or m_i in self.graph_outputs:
            return None
        op = self.g.Operators(k)
        oc = self.model.OperatorCodes(op.OpcodeIndex())
        if BUILTIN_NAMES.get(max(oc.BuiltinCode(), oc.DeprecatedBuiltinCode())) != "MUL":
            return None
        if op.BuiltinOptions() and options(op, tflite.MulOptions).FusedActivationFunction() != ACT_NONE:
            return None
        ins = [int(i) for i in op.InputsAsNumpy()]
        if x_i not in ins:
            return None
        others = [i for i in ins if i != x_i]
        if len(others) != 1 or others[0] in self.values:
            return None
        c = self.const(others[0])
        if c is None or c.size != 1 or c.dtype.kind != "f":
            return None
        alpha = float(c.reshape(()))
        return alpha if 0.0 <= alpha <= 1.0 else None

    def maximum(self, op, base):
        ins = [int(i) for i in op.InputsAsNumpy()]
        if self.fuse_leaky_relu and len(ins) == 2:
            for x_i, m_i in (ins, ins[::-1]):
                alpha = self.leaky_alpha(x_i, m_i)
                if alpha is not None and x_i in self.values:
                    # max(x, a*x) == (x if x >= 0 else a*x) for 0 <= a <= 1
                    return self.node("LeakyRelu", [self.act_input(x_i)], base, alpha=alpha)
        return self.binary(op, base, "Max", None)

    def concatenation(self, op, base):
        o = options(op, tflite.ConcatenationOptions)
        ins = list(op.InputsAsNumpy())
        rank = len(self.shape(ins[0]))
        axis = o.Axis() % rank
        if rank == 4:
            axis = NHWC_TO_NCHW_AXIS[axis]
        y = self.node("Concat", [self.operand(i, rank) for i in ins],
                      base + ("/concat" if o.FusedActivationFunction() else ""), axis=axis)
        return self.activation(y, o.FusedActivationFunction(), base)

    def strided_slice(self, op, base):
        o = options(op, tflite.StridedSliceOptions)
        if o.EllipsisMask() or o.NewAxisMask() or o.ShrinkAxisMask():
            raise ValueError(f"{base}: ellipsis/new-axis/shrink masks are not supported")
        if hasattr(o, "Offset") and o.Offset():
            raise ValueError(f"{base}: offset strided slice is not supported")
        ins = list(op.InputsAsNumpy())
        x_i = ins[0]
        begin, end, strides = (self.const(i).astype(np.int64) for i in ins[1:4])
        rank = len(self.shape(x_i))
        big = np.iinfo(np.int64).max
        starts, ends, axes, steps = [], [], [], []
        for ax in range(rank):
            st = int(strides[ax])
            b = int(begin[ax]) if not (o.BeginMask() >> ax) & 1 else (0 if st > 0 else big)
            e = int(end[ax]) if not (o.EndMask() >> ax) & 1 else (big if st > 0 else -big)
            if (o.BeginMask() >> ax) & 1 and (o.EndMask() >> ax) & 1 and st == 1:
                continue  # whole axis
            starts.append(b)
            ends.append(e)
            axes.append(NHWC_TO_NCHW_AXIS[ax] if rank == 4 else ax)
            steps.append(st)
        x = self.act_input(x_i)
        if not axes:
            return self.node("Identity", [x], base)
        arg = lambda n, v: self.add_init(f"{base}/{n}", np.array(v, np.int64))
        return self.node("Slice", [x, arg("starts", starts), arg("ends", ends), arg("axes", axes),
                                   arg("steps", steps)], base)

    def resize_bilinear(self, op, base):
        o = options(op, tflite.ResizeBilinearOptions)
        ins = list(op.InputsAsNumpy())
        x_i, size_i = ins[0], ins[1]
        h, w = (int(v) for v in self.const(size_i))
        n, _, _, c = self.shape(x_i)
        if o.AlignCorners() and o.HalfPixelCenters():
            raise ValueError(f"{base}: align_corners and half_pixel_centers both set")
        # TFLite: align_corners -> in = out * (in-1)/(out-1); half_pixel_centers ->
        # in = (out + 0.5) * in/out - 0.5 (clamped at 0); neither -> in = out * in/out.
        mode = "align_corners" if o.AlignCorners() else ("half_pixel" if o.HalfPixelCenters() else "asymmetric")
        sizes = self.add_init(base + "/sizes", np.array([n, c, h, w], np.int64))
        return self.node("Resize", [self.act_input(x_i), "", "", sizes], base, mode="linear",
                         coordinate_transformation_mode=mode)

    def dequantize_op(self, op, base):
        ins, outs = list(op.InputsAsNumpy()), list(op.OutputsAsNumpy())
        a = self.const(ins[0])
        if a is None:
            raise ValueError(f"{base}: DEQUANTIZE of a non-constant tensor is not supported")
        self.consts[outs[0]] = a.astype(np.float32)  # folded; fp16 or int8 -> float32
        return None

    # ---- graph ---------------------------------------------------------------------------
    def convert(self, input_name="im0", output_names=("depth",), output_indices=(0,)):
        g = self.g
        (in_i,) = [g.Inputs(k) for k in range(g.InputsLength())]
        in_shape = self.shape(in_i)
        self.used_names.add(input_name)
        x = self.node("Transpose", [input_name], self.tname(in_i) + "/nchw", perm=TO_NCHW)
        self.values[in_i] = (x, "nchw")
        handlers = {
            "CONV_2D": self.conv2d,
            "TRANSPOSE_CONV": self.transpose_conv,
            "ADD": lambda op, b: self.binary(op, b, "Add", tflite.AddOptions),
            "MUL": lambda op, b: self.binary(op, b, "Mul", tflite.MulOptions),
            "MAXIMUM": self.maximum,
            "CONCATENATION": self.concatenation,
            "STRIDED_SLICE": self.strided_slice,
            "RESIZE_BILINEAR": self.resize_bilinear,
            "DEQUANTIZE": self.dequantize_op,
        }
        self.graph_outputs = {g.Outputs(k) for k in range(g.OutputsLength())}
        for k in range(g.OperatorsLength()):
            op = g.Operators(k)
            for i in op.InputsAsNumpy():
                self.consumers[int(i)] = self.consumers.get(int(i), 0) + 1
            for i in op.OutputsAsNumpy():
                self.producer[int(i)] = k
        for k in range(g.OperatorsLength()):
            op = g.Operators(k)
            oc = self.model.OperatorCodes(op.OpcodeIndex())
            code = max(oc.BuiltinCode(), oc.DeprecatedBuiltinCode())
            kind = BUILTIN_NAMES.get(code, str(code))
            if kind not in handlers:
                raise ValueError(f"operator {k}: {kind} is not supported")
            out_i = int(op.OutputsAsNumpy()[0])
            y = handlers[kind](op, self.tname(out_i))
            if y is not None:
                self.set_output(out_i, y)
        graph_outputs = [g.Outputs(k) for k in range(g.OutputsLength())]
        outs = []
        for name, idx in zip(output_names, output_indices):
            t_i = graph_outputs[idx]
            self.used_names.add(name)
            self.nodes.append(helper.make_node("Transpose", [self.values[t_i][0]], [name],
                                               name="n:" + name, perm=TO_NHWC))
            outs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, self.shape(t_i)))
        graph = helper.make_graph(
            self.nodes, "pydnet",
            [helper.make_tensor_value_info(input_name, TensorProto.FLOAT, in_shape)], outs, self.inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                  producer_name="tools/models/pydnet_to_onnx.py")
        model.ir_version = IR_VERSION
        model = prune(model)
        onnx.checker.check_model(model, full_check=True)
        return model


def prune(model):
    """Drop nodes and initialisers that no graph output depends on."""
    g = model.graph
    needed = {o.name for o in g.output}
    keep = []
    for n in reversed(g.node):
        if any(o in needed for o in n.output):
            keep.append(n)
            needed.update(i for i in n.input if i)
    keep.reverse()
    del g.node[:]
    g.node.extend(keep)
    inits = [t for t in g.initializer if t.name in needed]
    del g.initializer[:]
    g.initializer.extend(inits)
    return model


def float_weights_tflite(buf):
    """The TFLite model with every quantised constant replaced by its float32 dequantisation,
    so that the TFLite runtime runs plain float kernels (reference for the conversion)."""
    import flatbuffers
    from ai_edge_litert import schema_py_generated as S

    m = S.ModelT.InitFromPackedBuf(buf, 0)
    quantised = (S.TensorType.INT8, S.TensorType.UINT8, S.TensorType.INT16)
    np_int = {S.TensorType.INT8: np.int8, S.TensorType.UINT8: np.uint8, S.TensorType.INT16: np.int16}
    for sg in m.subgraphs:
        for t in sg.tensors:
            q = t.quantization
            data = m.buffers[t.buffer].data if t.buffer < len(m.buffers) else None
            if t.type not in quantised or q is None or q.scale is None or len(q.scale) == 0 or data is None:
                continue
            raw = np.frombuffer(np.asarray(data, np.uint8).tobytes(), np_int[t.type]).reshape(list(t.shape))
            deq = dequantize(raw, q.scale, q.zeroPoint, q.quantizedDimension)
            b = S.BufferT()
            b.data = np.frombuffer(deq.tobytes(), np.uint8)
            m.buffers.append(b)
            t.buffer = len(m.buffers) - 1
            t.type = S.TensorType.FLOAT32
            t.quantization = None
    builder = flatbuffers.Builder(len(buf) * 5)
    builder.Finish(m.Pack(builder), file_identifier=b"TFL3")
    return bytes(builder.Output())


def load_frame(path, width, height):
    """RGB / 255 as float32 [1, height, width, 3], bilinear resize."""
    from PIL import Image

    img = Image.open(path).convert("RGB").resize((width, height), Image.BILINEAR)
    return (np.asarray(img, dtype=np.float32) / 255.0)[None]


def ort_session(source, threads):
    import onnxruntime as ort

    so = ort.SessionOptions()
    if threads:
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
    return ort.InferenceSession(source, so, providers=["CPUExecutionProvider"])


def median_ms(fn, inputs, warmup=2):
    """Median wall time in ms of fn over `inputs` (one call each) after `warmup` calls."""
    for _ in range(warmup):
        fn(inputs[0])
    times = []
    for x in inputs:
        t0 = time.perf_counter()
        fn(x)
        times.append((time.perf_counter() - t0) * 1000.0)
    return round(statistics.median(times), 1)


class TfliteRunner:
    def __init__(self, content, default_delegates=True):
        from ai_edge_litert.interpreter import Interpreter, OpResolverType

        # default: the XNNPACK delegate; otherwise the built-in kernels alone
        kind = OpResolverType.AUTO if default_delegates else OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES
        self.interp = Interpreter(model_content=content, experimental_op_resolver_type=kind)
        self.interp.allocate_tensors()
        self.inp = self.interp.get_input_details()[0]
        self.outs = self.interp.get_output_details()

    def __call__(self, x):
        self.interp.set_tensor(self.inp["index"], x)
        self.interp.invoke()
        return [self.interp.get_tensor(d["index"]).copy() for d in self.outs]


def diff(got, ref):
    """rel: max |got - ref| / max |ref|; *_elem_rel: of |got - ref| / |ref| per element."""
    d = np.abs(got.astype(np.float64) - ref.astype(np.float64))
    e = d / np.maximum(np.abs(ref), 1e-12)
    return {"max_abs": float(d.max()), "rel": float(d.max() / np.abs(ref).max()),
            "max_elem_rel": float(e.max()), "median_elem_rel": float(np.median(e)), "mean_abs": float(d.mean())}


def worst(rows):
    return {k: max(r[k] for r in rows) for k in rows[0]}


def verify(buf, out_path, frames_dir):
    original = TfliteRunner(buf)
    original_builtin = TfliteRunner(buf, default_delegates=False)
    float_ref = TfliteRunner(float_weights_tflite(buf))
    _, h, w, _ = (int(v) for v in original.inp["shape"])
    frames = [load_frame(os.path.join(frames_dir, n), w, h) for n in VERIFY_FRAMES]
    # all three outputs, only for this check
    full = Converter(buf).convert(output_names=("depth", "depth_1", "depth_2"), output_indices=(0, 1, 2))
    sess_full = ort_session(full.SerializeToString(), 0)
    sess = ort_session(out_path, 0)
    rng = np.random.default_rng(0)
    vs_float, vs_float_all, vs_orig, self_noise, kernels, ranges = [], [], [], [], [], []
    for x in frames:
        (depth,) = sess.run(None, {"im0": x})
        got = sess_full.run(None, {"im0": x})
        if not np.array_equal(depth, got[0]):
            raise AssertionError("saved model and three-output model disagree")
        ref_f, ref_o = float_ref(x), original(x)
        vs_float.append(diff(depth, ref_f[0]))
        vs_float_all.append(max(diff(g, r)["rel"] for g, r in zip(got, ref_f)))
        vs_orig.append(diff(depth, ref_o[0]))
        # the original's own change when every input value moves by one float32 ulp
        x1 = np.nextafter(x, np.where(rng.random(x.shape) < 0.5, -np.inf, np.inf).astype(np.float32))
        self_noise.append(diff(original(x1)[0], ref_o[0]))
        kernels.append(diff(original_builtin(x)[0], ref_o[0]))
        ranges.append([round(float(np.percentile(ref_o[0], p)), 2) for p in (0, 1, 50, 99, 100)])
    sess1 = ort_session(out_path, 1)
    run = lambda s: (lambda x: s.run(None, {"im0": x}))
    return {
        "frames": VERIFY_FRAMES,
        "tflite_depth_percentiles_0_1_50_99_100": ranges,
        "vs_tflite_float_weights": worst(vs_float),
        "vs_tflite_float_weights_all_outputs_rel": max(vs_float_all),
        "vs_tflite_original": worst(vs_orig),
        "tflite_original_1ulp_input_change": worst(self_noise),
        "tflite_original_builtin_vs_xnnpack": worst(kernels),
        "ort_ms_1thread": median_ms(run(sess1), frames),
        "ort_ms_default_threads": median_ms(run(sess), frames),
        "tflite_original_ms_default": median_ms(original, frames),
        "onnxruntime": __import__("onnxruntime").__version__,
        "cpus": os.cpu_count(),
        "loadavg_1min": round(os.getloadavg()[0], 2),  # other work on the machine skews the times
    }


MANIFEST_ENTRY = """# Written by tools/models/pydnet_to_onnx.py next to the converted model. The weights are
# for research use only, so this entry is not in the project's models/manifest.toml:
# `perceive-bench mono-depth --manifest THIS_FILE` reads it.
[[model]]
name = "depth.pydnet"
file = "{file}"
sha256 = "{sha256}"
source = "GitHub FilippoAleotti/mobilePydnet @ 0fc30306, optimized_pydnet++.tflite (sha256 {tflite_sha256}), converted by tools/models/pydnet_to_onnx.py"
source_version = "0fc30306"
licence = "code Apache-2.0; weights for research use only"
description = "PyDNet++ monocular depth, relative (grows with depth, no metric scale)"
output_kind = "relative_depth"
inputs = [{{ name = "im0", dtype = "float32", shape = [1, 448, 640, 3] }}]
outputs = [{{ name = "depth", dtype = "float32", shape = [1, 448, 640, 1] }}]
[model.preprocessing]
width = 640
height = 448
layout = "nhwc"
channels = "rgb"
scale = 0.00392156862745098
"""


def write_manifest(onnx_path, sha256, tflite_sha256):
    """manifest.toml beside the model, with the one entry that describes it."""
    path = os.path.join(os.path.dirname(os.path.abspath(onnx_path)), "manifest.toml")
    with open(path, "w") as f:
        f.write(MANIFEST_ENTRY.format(file=os.path.basename(onnx_path), sha256=sha256,
                                      tflite_sha256=tflite_sha256))
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tflite", default=DEFAULT_TFLITE, help="input .tflite (default: %(default)s)")
    ap.add_argument("--out", default=DEFAULT_OUT, help="output .onnx (default: %(default)s)")
    ap.add_argument("--verify", metavar="FRAMES_DIR", help="compare with the TFLite runtime on "
                    + ", ".join(VERIFY_FRAMES) + " of this folder and time ONNX Runtime")
    ap.add_argument("--no-fuse", action="store_true", help="keep MUL + MAXIMUM instead of LeakyRelu")
    args = ap.parse_args(argv)

    with open(args.tflite, "rb") as f:
        buf = f.read()
    model = Converter(buf, fuse_leaky_relu=not args.no_fuse).convert()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    onnx.save(model, args.out)
    dims = lambda v: [d.dim_value for d in v.type.tensor_type.shape.dim]
    result = {
        "out": os.path.abspath(args.out),
        "sha256": sha256_of(args.out),
        "bytes": os.path.getsize(args.out),
        "tflite_sha256": hashlib.sha256(buf).hexdigest(),
        "input": {"name": model.graph.input[0].name, "shape": dims(model.graph.input[0]), "layout": "nhwc"},
        "output": {"name": model.graph.output[0].name, "shape": dims(model.graph.output[0])},
        "opset": OPSET,
        "ir_version": model.ir_version,
    }
    result["manifest"] = write_manifest(args.out, result["sha256"], result["tflite_sha256"])
    if args.verify:
        result.update(verify(buf, args.out, args.verify))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
