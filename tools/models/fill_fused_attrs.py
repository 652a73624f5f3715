"""Adds the attributes tf2onnx expects on TFJS `_FusedConv2D` / `FusedDepthwiseConv2dNative`
/ `_FusedMatMul` nodes when a TFJS graph model omits them (defaults of TensorFlow).

usage: fill_fused_attrs.py in/model.json out/model.json
"""
import json
import sys

DEFAULTS = {
    "_FusedConv2D": {"data_format": {"s": "TkhXQw=="}, "dilations": {"list": {"i": ["1", "1", "1", "1"]}},
                     "epsilon": {"f": 0.0}, "use_cudnn_on_gpu": {"b": True}, "explicit_paddings": {"list": {}}},
    "FusedDepthwiseConv2dNative": {"data_format": {"s": "TkhXQw=="}, "dilations": {"list": {"i": ["1", "1", "1", "1"]}},
                                   "explicit_paddings": {"list": {}}},
    "_FusedMatMul": {"transpose_a": {"b": False}, "transpose_b": {"b": False}, "epsilon": {"f": 0.0}},
}

def main(src, dst):
    with open(src) as f:
        model = json.load(f)
    filled = 0
    for node in model["modelTopology"]["node"]:
        for key, value in DEFAULTS.get(node.get("op"), {}).items():
            attrs = node.setdefault("attr", {})
            if key not in attrs:
                attrs[key] = value
                filled += 1
    with open(dst, "w") as f:
        json.dump(model, f)
    print(f"filled {filled} attributes")

if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
