// Everything of the tokenizer module: vocabulary, quantization, the A.5 preprocessing, the
// serializer, the detokenizer with its post-processing, the grammar mask and token files.
#pragma once

#include "meshmosaic/tokenizer/detokenizer.h"
#include "meshmosaic/tokenizer/grammar.h"
#include "meshmosaic/tokenizer/preprocess.h"
#include "meshmosaic/tokenizer/quantize.h"
#include "meshmosaic/tokenizer/serializer.h"
#include "meshmosaic/tokenizer/token_io.h"
#include "meshmosaic/tokenizer/vocab.h"
